# ICON as a Snakemake workflow: video -> frames -> person crops -> fitted bodies (job
# observe) -> refined bodies and clothed normals -> clothed meshes (job meshes) -> an
# animatable avatar (see README.md).
# Run with `icon run` or `snakemake --cores 2` (the default profile in profiles/default
# is picked up automatically); parameters in config/config.yaml.
from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/observe.smk"
include: "workflow/rules/meshes.smk"
include: "workflow/rules/avatar.smk"
include: "workflow/rules/animate.smk"
include: "workflow/rules/synth.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/evaluate.smk"


# Contact sheets, manifests and the final target take seconds: on a cluster they run on
# the submitting machine instead of waiting in the queue.
localrules:
    all,
    synth_sheet,
    synth_manifest,
    synth,


onstart:
    # this run owns the locks Snakemake just wrote: a later run may remove them if this
    # one is killed (icon.stages.runlock)
    record_owner(LOCKS_AT_START)


rule all:
    input:
        all_targets,
    default_target: True
