from icon.weights import evaluation_checkpoints


rule evaluate:
    """The paper's comparison table on the synthetic test splits (icon/eval/): Chamfer,
    P2S and normal error per row, for test-fp, test-nfp and both."""
    input:
        checkpoints=evaluation_checkpoints(config["evaluate"]),
    output:
        table=report("results/eval/benchmark.md", caption="../report/evaluation.rst",
                     category="evaluation", labels={"figure": "table"}),
        csv="results/eval/benchmark.csv",
        picture=report("results/eval/test_nfp_frame.png", caption="../report/evaluation.rst",
                       category="evaluation", labels={"figure": "test-nfp frame"}),
    params:
        settings=config["evaluate"],
    log:
        "logs/evaluate/evaluate.log",
    benchmark:
        "benchmarks/evaluate/evaluate.tsv"
    threads: 2
    resources:
        mem_mb=8000,
        runtime=60,
    conda:
        "../envs/icon.yaml"
    script:
        "../scripts/evaluate.py"
