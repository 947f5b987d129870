rule observe:
    """One subject's frames, person crops (MediaPipe Pose), landmarks and fitted body, with
    the crops' and the fits' contact sheets (icon.stages.chain.observe_subject). One job a
    subject; the stages inside are kept in results/{subject}/.memo, so that a changed
    setting reruns only the stages it changes."""
    input:
        source=subject_source,
        lifter=lifter_checkpoint(),
    output:
        frames=directory("results/{subject}/frames"),
        segment=directory("results/{subject}/segment"),
        segment_sheet=report("results/{subject}/segment_sheet.png",
                             caption="../report/segment_sheet.rst", category="segment",
                             labels={"subject": "{subject}", "figure": "crops"}),
        landmarks="results/{subject}/landmarks.json",
        fit=directory("results/{subject}/fit"),
        fit_sheet=report("results/{subject}/fit_sheet.png", caption="../report/fit_sheet.rst",
                         category="fit", labels={"subject": "{subject}", "figure": "fits"}),
    params:
        frames=config["frames"],
        segment=config["segment"],
        fit=fit_settings(),
        video=config["hps"]["video"],
        params_dir=user_params_dir,
        memo=config["memo"],
    log:
        log="logs/observe/{subject}.log",
        stages="logs/observe/{subject}.json",
    benchmark:
        "benchmarks/observe/{subject}.tsv"
    resources:
        mem_mb=lambda wc, attempt: 4000 + 4000 * attempt,
        runtime=lambda wc, attempt: job_minutes(wc.subject, "observe", attempt),
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/observe.py"
