%
(dobguard example part program: a pocket with rounded corners, then two drilled holes)
(work offset G54: the block's top corner; tool 1, length in H1; millimetres)
N10 G21 G17 G90 G54
N20 G43 H1 G0 Z20.
N30 G0 X20. Y15.
N40 S8000 M3
N50 G1 Z-2. F600.
N60 G1 X50. F3000.
N70 G3 X55. Y20. I0. J5.
N80 G1 Y30.
N90 G3 X50. Y35. I-5. J0.
N100 G1 X20.
N110 G3 X15. Y30. R5.
N120 G1 Y20.
N130 G3 X20. Y15. R5.
N140 G0 Z5.
(drilling: feed down, dwell at the bottom, rapid out)
N150 G0 X80. Y25.
N160 G1 Z-8. F300.
N170 G4 P0.2
N180 G0 Z5.
N190 G0 X110. Y25.
N200 G1 Z-8. F300.
N210 G4 P0.2
N220 G0 Z20.
N230 M5
N240 M30
