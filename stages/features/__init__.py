"""Spatio-temporal motion features (seed 3.2-3.4): COM, inverted pendulum, support, gait,
the 69-dimensional frame vector. ``compute.compute_features`` does the work;
``stage.FeaturesStage`` is the pipeline stage; ``stages.feature_matrix.load_feature_matrix`` reads it back.
"""
