"""Experiments: the ablation grid. The only package that imports both training and evaluation."""
