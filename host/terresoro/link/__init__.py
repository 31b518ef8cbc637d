"""terresoro.link"""
