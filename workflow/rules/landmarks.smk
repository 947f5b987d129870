rule landmarks:
    """MediaPipe Pose's 33 landmarks (crop pixels and metric world landmarks) of every
    crop the segment checkpoint kept, in one JSON per subject."""
    input:
        "results/{subject}/segment",
    output:
        "results/{subject}/landmarks.json",
    log:
        "logs/landmarks/{subject}.log",
    benchmark:
        "benchmarks/landmarks/{subject}.tsv"
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/landmarks.py"
