"""executive"""
