# One planned rear-axle state (the StateIndex layout of lilo_common.state).
builtin_interfaces/Time stamp
float64 x
float64 y
float64 heading
float64 velocity_x
float64 velocity_y
float64 acceleration_x
float64 acceleration_y
float64 steering_angle
float64 steering_rate
float64 angular_velocity
float64 angular_acceleration
