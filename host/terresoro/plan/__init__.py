"""terresoro.plan"""
