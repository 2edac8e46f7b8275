%
(dobguard crash scenario, -z: a rapid plunge into the workpiece top, G0 Z-10. for G1 Z-10. F300.)
(work offset G54: the workpiece's top corner; tool 1; millimetres)
N10 G21 G17 G90 G54
N20 G43 H1 G0 Z20.
N30 G0 X50. Y50.
N40 S8000 M3
N50 G0 Z-10. (the crash)
N70 M5
N80 M30
