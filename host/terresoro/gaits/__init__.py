"""terresoro.gaits"""
