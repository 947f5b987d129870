rule synth_shard:
    """One shard of synthetic clothed humans (independent of every other shard)."""
    output:
        "results/synth/{split}/shard_{shard}.zip",
    params:
        seed=config["synth"]["seed"],
        subjects_per_shard=config["synth"]["subjects_per_shard"],
        views=config["synth"]["views"],
        size=config["synth"]["size"],
        resolution=config["synth"]["resolution"],
        cloth=config["synth"]["cloth"],
        look=config["synth"]["look"],
    log:
        "logs/synth_shard/{split}_{shard}.log",
    benchmark:
        "benchmarks/synth_shard/{split}_{shard}.tsv"
    resources:
        mem_mb=4000,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/synth_shard.py"


rule synth_sheet:
    """Contact sheet of one shard: RGB, clothed normals front/back, body normals."""
    input:
        "results/synth/{split}/shard_{shard}.zip",
    output:
        report("results/synth/{split}/shard_{shard}.png", caption="../report/synth.rst",
               category="synth", labels={"split": "{split}", "shard": "{shard}"}),
    log:
        "logs/synth_sheet/{split}_{shard}.log",
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/synth_sheet.py"


rule synth_manifest:
    """The split's manifest: its shards, sample counts, seeds and generator version."""
    input:
        shards=synth_shard_files,
        sheets=synth_sheet_files,
    output:
        "results/synth/{split}/manifest.json",
    log:
        "logs/synth_manifest/{split}.log",
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/synth_manifest.py"


rule synth:
    """Build the synthetic dataset of every split configured under `synth.shards`."""
    input:
        synth_targets,


rule fitted_bodies:
    """The body the pipeline fits to each sample of one shard (segment, landmarks, fit with
    the workflow's hps settings), as vertices and normal maps in the sample's frame: a
    training input of the normal networks when train_normals.fitted_prob > 0 and of the
    implicit function when train_implicit.fitted_fraction > 0 (icon.normals.fitted)."""
    input:
        shard="results/synth/{split}/shard_{shard}.zip",
        lifter=lifter_checkpoint(),
    output:
        "results/synth/{split}/fitted_{shard}.npz",
    params:
        hps=config["hps"],
        segment=config["segment"],
    log:
        "logs/fitted_bodies/{split}_{shard}.log",
    benchmark:
        "benchmarks/fitted_bodies/{split}_{shard}.tsv"
    resources:
        mem_mb=4000,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/fitted_bodies.py"
