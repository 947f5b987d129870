checkpoint frames:
    """Decode a subject's video / images into numbered frames plus frames.json."""
    input:
        subject_source,
    output:
        directory("results/{subject}/frames"),
    params:
        stride=config["frames"]["stride"],
        fps=config["frames"]["fps"],
        max_frames=config["frames"]["max_frames"],
        max_side=config["frames"]["max_side"],
    log:
        "logs/frames/{subject}.log",
    benchmark:
        "benchmarks/frames/{subject}.tsv"
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/frames.py"
