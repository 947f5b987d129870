rule reconstruct:
    """The raw clothed surface of one frame: the implicit function on ICON's local features
    of the refined body and the final normal maps. Not temp(): a change of the clean
    settings must not re-run the reconstruction."""
    input:
        body="results/{subject}/refine/{frame}/refined_body.json",
        normal_front="results/{subject}/refine/{frame}/normal_front.png",
        normal_back="results/{subject}/refine/{frame}/normal_back.png",
        implicit=implicit_checkpoint(),
    output:
        mesh="results/{subject}/mesh_raw/{frame}.ply",
        stats="results/{subject}/mesh_raw/{frame}.json",
    params:
        settings=reconstruct_settings(),
    log:
        "logs/reconstruct/{subject}/{frame}.log",
    benchmark:
        "benchmarks/reconstruct/{subject}/{frame}.tsv"
    resources:
        mem_mb=4000,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/reconstruct.py"


rule clean:
    """Clean one frame's raw mesh (repair, keep the person, fill holes, remesh, smooth) and
    export it as OBJ, PLY and GLB."""
    input:
        "results/{subject}/mesh_raw/{frame}.ply",
    output:
        obj="results/{subject}/mesh/{frame}/mesh.obj",
        ply="results/{subject}/mesh/{frame}/mesh.ply",
        glb="results/{subject}/mesh/{frame}/mesh.glb",
        record="results/{subject}/mesh/{frame}/clean.json",
    params:
        settings=config["clean"],
    log:
        "logs/clean/{subject}/{frame}.log",
    benchmark:
        "benchmarks/clean/{subject}/{frame}.tsv"
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/clean.py"


rule colour:
    """Vertex colours of one frame's cleaned mesh from its crop; the mesh over the crop and
    a four-view turntable to judge it."""
    input:
        mesh="results/{subject}/mesh/{frame}/mesh.ply",
        segment="results/{subject}/segment",
        body="results/{subject}/refine/{frame}/refined_body.json",
    output:
        ply="results/{subject}/coloured/{frame}/mesh.ply",
        glb="results/{subject}/coloured/{frame}/mesh.glb",
        overlay=report("results/{subject}/coloured/{frame}/overlay.png", category="mesh",
                       subcategory="{subject}",
                       labels={"frame": "{frame}", "figure": "mesh over the crop"}),
        turntable=report("results/{subject}/coloured/{frame}/turntable.png",
                         category="mesh", subcategory="{subject}",
                         labels={"frame": "{frame}", "figure": "turntable"}),
        record="results/{subject}/coloured/{frame}/colour.json",
    log:
        "logs/colour/{subject}/{frame}.log",
    benchmark:
        "benchmarks/colour/{subject}/{frame}.tsv"
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/colour.py"


rule mesh_sheet:
    """Contact sheet of a subject's meshes: per fitted frame, the mesh over its crop and
    its turntable."""
    input:
        overlays=fitted_frame_files("results/{subject}/coloured/{frame}/overlay.png"),
        turntables=fitted_frame_files("results/{subject}/coloured/{frame}/turntable.png"),
    output:
        report("results/{subject}/mesh_sheet.png", category="mesh"),
    log:
        "logs/mesh_sheet/{subject}.log",
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/mesh_sheet.py"
