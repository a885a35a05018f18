# AscTec Hummingbird-like quad-X, the paper's vehicle (Yel & Bezzo fly a Hummingbird).
# Every constant carries its SI unit and where it comes from. Geometry is PX4 quad-X:
# motor 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW), 4 rear-right (CW).
name: hummingbird
description: AscTec Hummingbird-like quadrotor, 0.5 kg, 0.17 m arms, quad-X
mass:                   {value: 0.500,   unit: kg,            source: "RotorPy hummingbird_params.py (Folk et al. 2023)"}
inertia_xx:             {value: 3.65e-3, unit: kg m^2,        source: "RotorPy hummingbird_params.py"}
inertia_yy:             {value: 3.68e-3, unit: kg m^2,        source: "RotorPy hummingbird_params.py"}
inertia_zz:             {value: 7.03e-3, unit: kg m^2,        source: "RotorPy hummingbird_params.py"}
arm_length:             {value: 0.17,    unit: m,             source: "RotorPy hummingbird_params.py (rotor distance from the centre of mass)"}
thrust_coefficient:     {value: 5.57e-6, unit: N/(rad/s)^2,   source: "RotorPy hummingbird_params.py k_eta"}
moment_coefficient:     {value: 1.36e-7, unit: N m/(rad/s)^2, source: "RotorPy hummingbird_params.py k_m"}
rotor_speed_max:        {value: 950.0,   unit: rad/s,         source: "AscTec Hummingbird datasheet, 20 N maximum total thrust: sqrt(20 N / 4 / k_f)"}
motor_time_constant_up:   {value: 0.005, unit: s,             source: "RotorPy hummingbird_params.py tau_m"}
motor_time_constant_down: {value: 0.005, unit: s,             source: "RotorPy hummingbird_params.py tau_m"}
rotor_drag_coefficient: {value: 1.19e-4, unit: kg/rad,        source: "RotorPy hummingbird_params.py k_d (horizontal rotor drag, per rotor, times rotor speed)"}
induced_inflow_coefficient: {value: 2.32e-4, unit: kg/rad,    source: "RotorPy hummingbird_params.py k_z"}
parasitic_drag_x:       {value: 0.5e-2,  unit: N/(m/s)^2,     source: "RotorPy hummingbird_params.py c_Dx"}
parasitic_drag_y:       {value: 0.5e-2,  unit: N/(m/s)^2,     source: "RotorPy hummingbird_params.py c_Dy"}
parasitic_drag_z:       {value: 1.0e-2,  unit: N/(m/s)^2,     source: "RotorPy hummingbird_params.py c_Dz"}
battery_cells:          {value: 3,       unit: "1",           source: "AscTec Hummingbird: 3S 2100 mAh LiPo"}
battery_capacity:       {value: 2.1,     unit: A h,           source: "AscTec Hummingbird: 3S 2100 mAh LiPo"}
