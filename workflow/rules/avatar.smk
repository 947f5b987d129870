rule avatar:
    """One subject's animatable avatar from its coloured per-frame meshes and refined
    bodies: visibility-weighted training, colours, a texture baked from the crops, a rigged
    GLB, and the avatar animated to a motion it was not trained on. Resumable: the state is
    results/{subject}/avatar_train/checkpoint.pt (params.train_dir, not an output, so a
    killed job resumes from it; written atomically every checkpoint_every steps; kept
    afterwards; other settings or data: afresh)."""
    input:
        fit="results/{subject}/fit",
        coloured="results/{subject}/coloured",
        refine="results/{subject}/refine",
        segment="results/{subject}/segment",
    output:
        glb="results/{subject}/avatar/avatar.glb",
        ply="results/{subject}/avatar/canonical.ply",
        model="results/{subject}/avatar/avatar.pt",
        motion=report("results/{subject}/avatar/motion.gif", caption="../report/avatar.rst",
                      category="avatar",
                      labels={"subject": "{subject}", "figure": "motion"}),
        motion_turntable="results/{subject}/avatar/motion_turntable.png",
        turntable=report("results/{subject}/avatar/canonical_turntable.png",
                         caption="../report/avatar.rst", category="avatar",
                         labels={"subject": "{subject}", "figure": "canonical"}),
        loss=report("results/{subject}/avatar/loss_curve.png", caption="../report/avatar.rst",
                    category="avatar", labels={"subject": "{subject}", "figure": "loss"}),
        record="results/{subject}/avatar/avatar.json",
        # with a texture (avatar.texture_size > 0): the textured OBJ, its material, its image
        texture=multiext("results/{subject}/avatar/canonical", ".obj", ".mtl", ".png")
        if config["avatar"]["texture_size"]
        else [],
    params:
        # without `subjects`: choosing which subjects get avatars reruns none of the others
        settings={k: v for k, v in config["avatar"].items() if k != "subjects"},
        train_dir="results/{subject}/avatar_train",
    log:
        "logs/avatar/{subject}.log",
    benchmark:
        "benchmarks/avatar/{subject}.tsv"
    threads: 2  # the training's torch threads (Snakemake sets OMP_NUM_THREADS)
    resources:
        mem_mb=6000,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/avatar.py"
