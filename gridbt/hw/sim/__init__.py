"""hw/sim"""
