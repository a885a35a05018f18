# Holybro X500-class quad-X, as PX4's Gazebo model x500 describes it.
# PX4 quad-X numbering: motor 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW), 4 rear-right (CW).
name: x500
description: Holybro X500-class quadrotor, 2.0 kg, 0.246 m arms, quad-X
mass:                   {value: 2.0,      unit: kg,            source: "PX4-gazebo-models models/x500_base/model.sdf base_link mass"}
inertia_xx:             {value: 0.0216667, unit: kg m^2,       source: "PX4-gazebo-models x500_base/model.sdf ixx"}
inertia_yy:             {value: 0.0216667, unit: kg m^2,       source: "PX4-gazebo-models x500_base/model.sdf iyy"}
inertia_zz:             {value: 0.04,     unit: kg m^2,        source: "PX4-gazebo-models x500_base/model.sdf izz"}
arm_length:             {value: 0.246,    unit: m,             source: "PX4-gazebo-models x500_base/model.sdf rotor poses (±0.174 m, ±0.174 m)"}
thrust_coefficient:     {value: 8.54858e-6, unit: N/(rad/s)^2, source: "PX4-gazebo-models x500/model.sdf motorConstant"}
moment_coefficient:     {value: 1.36777e-7, unit: N m/(rad/s)^2, source: "PX4-gazebo-models x500/model.sdf momentConstant 0.016 m times motorConstant"}
rotor_speed_max:        {value: 1000.0,   unit: rad/s,         source: "PX4-gazebo-models x500/model.sdf maxRotVelocity"}
motor_time_constant_up:   {value: 0.0125, unit: s,             source: "PX4-gazebo-models x500/model.sdf timeConstantUp"}
motor_time_constant_down: {value: 0.025,  unit: s,             source: "PX4-gazebo-models x500/model.sdf timeConstantDown"}
rotor_drag_coefficient: {value: 8.06428e-5, unit: kg/rad,      source: "PX4-gazebo-models x500/model.sdf rotorDragCoefficient"}
induced_inflow_coefficient: {value: 0.0,  unit: kg/rad,        source: "Gazebo's MulticopterMotorModel has no induced-inflow term"}
parasitic_drag_x:       {value: 1.0e-2,   unit: N/(m/s)^2,     source: "estimate: 0.5 * 1.2 kg/m^3 * 0.017 m^2 frontal area * Cd 1.0"}
parasitic_drag_y:       {value: 1.0e-2,   unit: N/(m/s)^2,     source: "estimate, as parasitic_drag_x"}
parasitic_drag_z:       {value: 3.0e-2,   unit: N/(m/s)^2,     source: "estimate: top area about 3 times the frontal area"}
battery_cells:          {value: 4,        unit: "1",           source: "Holybro X500 V2: 4S LiPo"}
battery_capacity:       {value: 5.0,      unit: A h,           source: "Holybro X500 V2: 4S 5000 mAh LiPo"}
