"""Physical constants and the coordinate conventions of the model (docs/model.md).

The origin is the pole tip in the box, 0.20 m below ground (deviation D9); X runs along the
runway away from the landing mat, Y up.
"""
G = 9.81  #: gravitational acceleration (m/s^2), as in the thesis
GROUND_Y = 0.20  #: ground level (m above the origin, the pole tip in the box; deviation D9)
#: default bar zone (m): the peak may lie from above the back of the box (x = 0) to 0.80 m
#: towards the mat (deviation D9)
BAR_ZONE = (-0.80, 0.0)
#: the largest take-off speed |(vx, vy)| a problem may give (m/s): above the fastest sprinters'
#: top speed (12.4 m/s; the best vaulters take off at about 10 m/s), so that a speed typed in
#: km/h (-31.3 for -8.7 m/s) is an error, not a vault
MAX_TAKEOFF_SPEED = 13.0
#: the smallest bending stiffness B = EI a problem's pole may have (N m^2): vaulting poles are
#: about 1000-6000 N m^2, so that a stiffness typed in kN m^2 (2.522) is an error, not a vault
#: of nan (a pole that folds at once)
MIN_POLE_STIFFNESS = 100.0
