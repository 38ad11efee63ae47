"""Time integration: Runge-Kutta tableaux and time-step bounds."""
