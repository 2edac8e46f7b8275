%
(dobguard crash scenario, -x: a rapid back past the fixture's clamp, 5 mm below its top)
(work offset G54: the workpiece's top corner; tool 1; millimetres)
N10 G21 G17 G90 G54
N20 G43 H1 G0 Z20.
N30 G0 X220. Y50.
N40 S8000 M3
N50 G0 Z10.
N60 G0 X100. (the crash)
N70 M5
N80 M30
