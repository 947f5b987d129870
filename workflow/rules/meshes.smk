rule meshes:
    """The clothed mesh of every fitted frame of one subject: the body refined against the
    predicted clothed normals (the paper's Sec. 3.1; refine.loop_normals: the image-only
    networks or G_front / G_back), the final normal maps, the implicit reconstruction on
    ICON's local features, the cleaned mesh (OBJ, PLY, GLB) and its colours, pictures to
    judge each, and a contact sheet (icon.stages.chain.mesh_subject). One job a subject,
    the networks loaded once; the stages inside are kept per frame in
    results/{subject}/.memo, so that a changed setting reruns only what it changes."""
    input:
        fit="results/{subject}/fit",
        segment="results/{subject}/segment",
        normals=normals_checkpoint(),
        loop_normals=loop_normals_checkpoint(),
        implicit=implicit_checkpoint(),
    output:
        refine=report(directory("results/{subject}/refine"),
                      patterns=["{frame}/{figure}.png"], caption="../report/refine.rst",
                      category="refine", subcategory="{subject}",
                      labels={"frame": "{frame}", "figure": "{figure}"}),
        mesh_raw=directory("results/{subject}/mesh_raw"),
        mesh=directory("results/{subject}/mesh"),
        coloured=report(directory("results/{subject}/coloured"),
                        patterns=["{frame}/{figure}.png"], caption="../report/coloured.rst",
                        category="mesh", subcategory="{subject}",
                        labels={"frame": "{frame}", "figure": "{figure}"}),
        sheet=report("results/{subject}/mesh_sheet.png", caption="../report/mesh_sheet.rst",
                     category="mesh", subcategory="{subject}",
                     labels={"frame": "all", "figure": "sheet"}),
    params:
        refine=config["refine"],
        reconstruct=reconstruct_settings(),
        clean=config["clean"],
        colour=config["colour"],
        memo=config["memo"],
    log:
        log="logs/meshes/{subject}.log",
        stages="logs/meshes/{subject}.json",
    benchmark:
        "benchmarks/meshes/{subject}.tsv"
    # processes sharing a video's frames (each one thread): icon.stages.chain.mesh_subject
    threads: mesh_threads
    resources:
        mem_mb=lambda wc, attempt: 3000 + 1000 * attempt,
        runtime=lambda wc, attempt: job_minutes(wc.subject, "meshes", attempt),
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/meshes.py"
