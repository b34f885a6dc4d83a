# Table II's protocol (stepostone.yaml) over 16 courses: the rates' intervals narrow.
extends: stepostone.yaml
name: stepostone-16
trials: 16
