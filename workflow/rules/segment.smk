checkpoint segment:
    """Segment the person (MediaPipe Pose) and cut square RGBA crops; index.json lists
    the kept frames, which per-frame rules read through kept_frames()."""
    input:
        "results/{subject}/frames",
    output:
        directory("results/{subject}/segment"),
    params:
        size=config["segment"]["size"],
        margin=config["segment"]["margin"],
        threshold=config["segment"]["threshold"],
        min_area=config["segment"]["min_area"],
    log:
        "logs/segment/{subject}.log",
    benchmark:
        "benchmarks/segment/{subject}.tsv"
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/segment.py"


rule segment_sheet:
    """Contact sheet of a subject's person crops (skipped frames marked)."""
    input:
        "results/{subject}/segment",
    output:
        report("results/{subject}/segment_sheet.png", category="segment"),
    log:
        "logs/segment_sheet/{subject}.log",
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/segment_sheet.py"
