# SPDX-License-Identifier: Apache-2.0
import warp as wp

wp.config.quiet = True
