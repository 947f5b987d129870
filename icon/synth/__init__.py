"""Synthetic clothed humans: samplers for subjects (shape, skin, hair) and body poses.

:mod:`icon.synth.poses` draws poses from named families (fashion and hard poses) per split,
posing the rig of the subject's shape (:mod:`icon.synth.rig`) and rejecting
self-intersecting drafts (:mod:`icon.synth.self_intersection`);
:mod:`icon.synth.subjects` draws anny phenotypes, skin tones and hair parameters;
:mod:`icon.synth.splits` names the train / val / test splits and fixes each sample's
random streams by seed.
"""
