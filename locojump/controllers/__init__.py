"""Controllers for the Go2: leg kinematics, gait scheduling, swing legs and the centroidal QP."""
