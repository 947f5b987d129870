# Local runs (picked up automatically as the workflow profile; `icon run` passes it too).
cores: 2
keep-going: true
rerun-incomplete: true
printshellcmds: true
