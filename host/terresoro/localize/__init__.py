"""terresoro.localize"""
