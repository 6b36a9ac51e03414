# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/bench's workloads, one module each, and the shared measuring and report code (:mod:`.common`).

Each workload module has one ``bench_<name>(ctx)`` that writes its section of BENCHMARKS.md
through the bench's ``Context``.
"""
