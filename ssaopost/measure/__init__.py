"""Measuring the product, never imported by it: reference scenes with exact ground truth
(:mod:`ssaopost.measure.scenes`), speed against error (:mod:`ssaopost.measure.bench`) and the
performance figures (:mod:`ssaopost.measure.perf`) behind ``ssaopost bench``.
"""
