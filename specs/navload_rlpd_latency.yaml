# NavLoad as in navload_rlpd.yaml, over the controller trained with 0-20 ms of action latency
# (controller/go1_trot_latency.yaml) instead of the shipped go1_trot.
extends: [navload_rlpd.yaml, controller/go1_trot_latency.yaml]
name: navload_rlpd_latency
description: HiLMa-Res NavLoad with DroQ, then RLPD in the real-like target domain, latency-trained controller
