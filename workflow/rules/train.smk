rule train_implicit:
    """Train the implicit function on the synth train split (validated on val).
    Resumable: the state is results/train/implicit_train/checkpoint.pt (params.train_dir,
    not an output, so a killed job resumes from it; written atomically at every validation
    and every checkpoint_every steps; kept afterwards; other settings or data: afresh)."""
    input:
        train=synth_split_shards("train"),
        val=synth_split_shards("val"),
        fitted_train=fitted_split_files("train", "train_implicit"),
        fitted_val=fitted_split_files("val", "train_implicit"),
    output:
        checkpoint="results/train/implicit/implicit.pt",
        curve=report("results/train/implicit/loss.png", caption="../report/training.rst",
                     category="training", labels={"network": "implicit", "figure": "loss"}),
    params:
        settings=config["train_implicit"],
        train_dir="results/train/implicit_train",
    log:
        "logs/train_implicit/train.log",
    benchmark:
        "benchmarks/train_implicit/train.tsv"
    threads: 2
    resources:
        mem_mb=4000,  # measured peak 2.4 GB
        # minutes (measured: 21-28 on 2 cores); a retry after a time limit resumes from the
        # checkpoint with more time
        runtime=lambda wildcards, attempt: 60 * attempt,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/train_implicit.py"


rule train_normals:
    """Train G_front / G_back (and the ablation without the body prior) on synth train/val.
    Resumable: the state is results/train/normals_train/checkpoint.pt (params.train_dir,
    not an output, so a killed job resumes from it; written atomically at every validation
    and every checkpoint_every steps; kept afterwards; other settings or data: afresh)."""
    input:
        train=synth_split_shards("train"),
        val=synth_split_shards("val"),
        fitted_train=fitted_split_files("train"),
        fitted_val=fitted_split_files("val"),
    output:
        weights=("results/train/normals/normals.pt" if config["train_normals"]["prior"]
                 else "results/train/normals/normals_noprior.pt"),
        curve=report("results/train/normals/loss.png", caption="../report/training.rst",
                     category="training", labels={"network": "normals", "figure": "loss"}),
        grid=report("results/train/normals/val_grid.png", caption="../report/training.rst",
                    category="training",
                    labels={"network": "normals", "figure": "validation"}),
        history="results/train/normals/history.json",
    params:
        settings=config["train_normals"],
        train_dir="results/train/normals_train",
    log:
        "logs/train_normals/train.log",
    benchmark:
        "benchmarks/train_normals/train.tsv"
    threads: 2
    resources:
        mem_mb=16000,  # measured peak 13.0 GB
        # minutes (measured: 38 alone on 2 cores, 65 beside other jobs); see train_implicit
        runtime=lambda wildcards, attempt: 90 * attempt,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/train_normals.py"
