"""terresoro.sim"""
