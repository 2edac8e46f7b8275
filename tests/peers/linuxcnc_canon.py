"""LinuxCNC's RS274/NGC interpreter on a part program, its canonical calls printed at full precision.

Run by the Python that has LinuxCNC's ``gcode`` module (Debian's linuxcnc-uspace installs it for the
system's python3), not by the suite's: ``python3 linuxcnc_canon.py PROGRAM VARFILE TOOLS_JSON
[--block-delete]``.  ``VARFILE`` holds the interpreter's parameters (G54's offset, the home position) in
millimetres, ``TOOLS_JSON`` the tool table ``{"T": [length_mm, diameter_mm]}``; the tool numbers' index
is the tool mmap in ``$HOME/.tool.mmap``, which LinuxCNC's standalone ``rs274 -t`` writes (the caller
runs it first, with ``HOME`` a temporary folder).

Prints one JSON list per canonical call, ``[name, args...]``: lengths in inches as the ``gcode``
module gives them (it divides a metric program's by 25.4), every double as Python's repr keeps it.
The last line is ``["result", code, line, message]``.
"""

import ctypes
import json
import sys

import gcode  # LinuxCNC's interpreter (not on PyPI)

# the interpreter finds a tool's index in the tool data LinuxCNC shares as a file (tool_mmap_user)
ctypes.CDLL("libtooldata.so.0")._Z14tool_mmap_userv()

CALLS = ("straight_traverse", "straight_feed", "arc_feed", "dwell", "change_tool", "set_feed_rate", "tool_offset",
         "set_g5x_offset", "set_g92_offset", "set_xy_rotation", "set_plane")


class Canon:
    """What the interpreter calls back: the motion and the offsets are printed, the rest answered."""

    use_move_batches = False  # one call per canonical command (newer gcode modules batch otherwise)

    def __init__(self, parameter_file, tools, block_delete):
        self.parameter_file = parameter_file
        self.tools = tools
        self.block_delete = block_delete

    def __getattr__(self, name):
        def call(*args):
            if name in CALLS:
                print(json.dumps([name, *args]))
        return call

    def next_line(self, state):
        pass

    def get_external_length_units(self):
        return 1.0

    def get_external_angular_units(self):
        return 1.0

    def get_axis_mask(self):
        return 7  # x y z

    def get_block_delete(self):
        return self.block_delete

    def check_abort(self):
        return False

    def get_tool(self, pocket):
        # (toolno, x y z a b c u v w offsets, diameter, front angle, back angle, orientation), in mm
        if str(pocket) in self.tools:
            length, diameter = self.tools[str(pocket)]
            return (pocket, 0.0, 0.0, length, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, diameter, 0.0, 0.0, 0)
        return (-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)


def main():
    program, var, tools = sys.argv[1:4]
    canon = Canon(var, json.loads(tools), "--block-delete" in sys.argv[4:])
    result, line = gcode.parse(program, canon, "", "", "")
    print(json.dumps(["result", result, line, gcode.strerror(result) if result > gcode.MIN_ERROR else ""]))


if __name__ == "__main__":
    main()
