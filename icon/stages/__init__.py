"""The workflow's stages as pure library functions.

Each module holds the logic of one stage, callable without Snakemake; the rules'
scripts in ``workflow/scripts/`` only translate ``snakemake.*`` into plain arguments.

- :mod:`icon.stages.inputs`   which subjects the input folder holds
- :mod:`icon.stages.frames`   video / image folder -> numbered frame PNGs + frames.json
- :mod:`icon.stages.segment`  frames -> square RGBA person crops + index.json
- :mod:`icon.stages.refine`   crop + fitted body -> refined body + final clothed normal maps
- :mod:`icon.stages.reconstruct`  refined body + normal maps -> raw clothed surface
- :mod:`icon.stages.clean`    raw surface -> cleaned mesh (OBJ, PLY, GLB)
- :mod:`icon.stages.colour`   cleaned mesh + crop -> vertex colours, overlay, turntable
- :mod:`icon.stages.per_frame`  the files of those four stages' folders, and their readers
- :mod:`icon.stages.joblog`   send a job's logging (and native stderr) to its log file
"""
