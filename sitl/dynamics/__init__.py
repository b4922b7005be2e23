"""Pure vessel physics: derivatives, disturbances, leader schedules and the integrator."""
