"""Synthetic clothed humans: samplers for subjects (shape, skin, hair) and body poses.

:mod:`icon.synth.poses` draws poses from named families (fashion and hard poses), rejects
self-intersecting ones and fixes the train / val / test splits by seed;
:mod:`icon.synth.subjects` draws anny phenotypes, skin tones and hair parameters.
"""
