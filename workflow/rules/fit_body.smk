checkpoint fit_body:
    """Fit the body model (shape, pose, camera) to each kept frame's landmarks and person
    mask; index.json lists the fitted frames, which per-frame rules read through
    fitted_frames()."""
    input:
        segment="results/{subject}/segment",
        landmarks="results/{subject}/landmarks.json",
        lifter=lifter_checkpoint(),
    output:
        directory("results/{subject}/fit"),
    params:
        video=config["hps"]["video"],
        params_dir=user_params_dir,
        settings=fit_settings(),
    log:
        "logs/fit_body/{subject}.log",
    benchmark:
        "benchmarks/fit_body/{subject}.tsv"
    resources:
        mem_mb=4000,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/fit_body.py"


rule fit_sheet:
    """Contact sheet of a subject's body-fit overlays (frames not fitted marked)."""
    input:
        "results/{subject}/fit",
    output:
        report("results/{subject}/fit_sheet.png", category="fit"),
    log:
        "logs/fit_sheet/{subject}.log",
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/fit_sheet.py"
