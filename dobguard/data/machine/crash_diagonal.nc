%
(dobguard crash scenario, xy: a diagonal rapid into the workpiece's corner 5 mm below its top)
(work offset G54: the workpiece's top corner; tool 1; millimetres)
N10 G21 G17 G90 G54
N20 G43 H1 G0 Z20.
N30 G0 X-20. Y-20.
N40 S8000 M3
N50 G0 Z-5.
N60 G0 X30. Y30. (the crash)
N70 M5
N80 M30
