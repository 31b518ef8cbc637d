"""terresoro.loop"""
