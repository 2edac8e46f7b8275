/* The bytes of an FMU state: what get/set copies and serialize writes (see fmu_core.h).
 *
 * Apart from fmu_core.h so that a host written for the tests can read and
 * forge serialized states field by field (a state is untrusted input: the
 * layer checks every field on restore, fc_check_snapshot).
 */
#ifndef DOBGUARD_FMU_STATE_H
#define DOBGUARD_FMU_STATE_H

#include "core.h"

#define SNAPSHOT_MAGIC 0x53474244u /* "DBGS" */
#define SNAPSHOT_LAYOUT 1u

/* Everything a run changes: get/set FMU state copies it, serialize writes it. */
typedef struct {
    uint32_t magic, layout, size, fmi_version;
    uint64_t token_hash;
    int32_t phase, stop_time_defined;
    double start_time, stop_time;
    double time; /* the FMU's time: the end of the last communication step */
    ModelVars vars;
    ModelState ms;
    uint64_t checksum; /* FNV-1a over the bytes before it; written by serialize */
} Snapshot;

#endif
