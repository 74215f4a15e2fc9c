"""Exponential trajectory tracking for differential-drive robots (Petrov & Kralov 2025)."""
