rule train_implicit:
    """Train the implicit function on the synth train split (validated on val)."""
    input:
        train=synth_split_shards("train"),
        val=synth_split_shards("val"),
    output:
        checkpoint="results/train/implicit/implicit.pt",
        curve=report("results/train/implicit/loss.png", category="training"),
    params:
        settings=config["train_implicit"],
    log:
        "logs/train_implicit/train.log",
    benchmark:
        "benchmarks/train_implicit/train.tsv"
    threads: 2
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/train_implicit.py"
