# SPDX-License-Identifier: Apache-2.0
"""Benchmarks behind ``sphere-newton bench``: the stability study and the speed-accuracy chart."""
