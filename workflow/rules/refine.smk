rule refine:
    """Refine one frame's fitted body against predicted clothed normals (the paper's Sec.
    3.1; refine.loop_normals: the image-only networks or G_front / G_back), then predict
    the final clothed normal maps of the refined body at the crop's resolution."""
    input:
        segment="results/{subject}/segment",
        fit="results/{subject}/fit",
        normals=normals_checkpoint(),
        loop_normals=loop_normals_checkpoint(),
    output:
        body="results/{subject}/refine/{frame}/refined_body.json",
        mesh="results/{subject}/refine/{frame}/body.ply",
        normal_front="results/{subject}/refine/{frame}/normal_front.png",
        normal_back="results/{subject}/refine/{frame}/normal_back.png",
        loss=report("results/{subject}/refine/{frame}/loss.png", category="refine",
                    subcategory="{subject}", labels={"frame": "{frame}", "figure": "loss"}),
        overlay=report("results/{subject}/refine/{frame}/overlay.png", category="refine",
                       subcategory="{subject}",
                       labels={"frame": "{frame}", "figure": "before | after"}),
        gif="results/{subject}/refine/{frame}/loop.gif",
        record="results/{subject}/refine/{frame}/refine.json",
    params:
        settings=config["refine"],
    log:
        "logs/refine/{subject}/{frame}.log",
    benchmark:
        "benchmarks/refine/{subject}/{frame}.tsv"
    resources:
        mem_mb=3000,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/refine.py"
