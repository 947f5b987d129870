rule animate:
    """Subject {subject}'s avatar driven by the filmed motion of video subject {motion}
    (may be the same): {motion}'s refined bodies, upright, smoothed, feet on the floor,
    retargeted to the avatar's body; a video and the rigged avatar with the motion as a
    glTF animation (icon.stages.animate.animate_avatar). On demand, e.g.
    `snakemake results/demo/animated/demo/motion.mp4`."""
    input:
        avatar="results/{subject}/avatar/avatar.pt",
        canonical="results/{subject}/avatar/canonical.ply",
        frames="results/{motion}/frames",
        segment="results/{motion}/segment",
        fit="results/{motion}/fit",
        refine="results/{motion}/refine",
    output:
        video="results/{subject}/animated/{motion}/motion.mp4",
        glb="results/{subject}/animated/{motion}/motion.glb",
        turntable="results/{subject}/animated/{motion}/motion_turntable.png",
        record="results/{subject}/animated/{motion}/motion.json",
    params:
        settings=config["animate"],
    log:
        "logs/animate/{subject}/{motion}.log",
    benchmark:
        "benchmarks/animate/{subject}/{motion}.tsv"
    threads: 2  # torch threads of the posed meshes (Snakemake sets OMP_NUM_THREADS)
    resources:
        mem_mb=4000,
        runtime=animate_minutes,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/animate.py"
