"""plant/jsbsim"""
