"""hw/drivers"""
