# Reference covariances of R robustbase for tests/robust/test_inference.py (issue 13, item 4).
# Run from the repository root:  Rscript scripts/r_inference_refs.R ../shared/data/robust
# Writes tests/robust/data/r_inference.json: for each data set (last column = response, an
# intercept implied) lmrob's MM fit (default control: bisquare, c = 4.685061, S init with
# c = 1.54764, cov = ".vcov.avar1"; the best S start over 10 seeds), lmrob's S fit
# (method = "S", cov = ".vcov.w"; the smallest scale over the same seeds) and ltsReg's reweighted fit (default alpha = 0.5) with
# summary.lts's standard errors.
suppressPackageStartupMessages({library(robustbase); library(jsonlite)})
args <- commandArgs(trailingOnly = TRUE)
dir <- if (length(args)) args[1] else "../shared/data/robust"
sets <- c("stackloss", "hbk", "starsCYG", "wood", "salinity", "coleman", "delivery", "aircraft",
          "NOxEmissions")
out <- list(R = R.version.string, robustbase = as.character(packageVersion("robustbase")))
for (name in sets) {
  d <- read.csv(file.path(dir, paste0(name, ".csv")))
  X <- as.matrix(d[, -ncol(d), drop = FALSE]); y <- d[[ncol(d)]]
  # FAST-S is a random search: keep the lmrob fit with the smallest S scale over seeds 1..10
  # (the S objective; on hbk seed 1 stops in a worse local minimum, scale 0.7964 vs 0.7892)
  mm <- NULL
  s <- NULL
  for (seed in 1:10) {
    set.seed(seed)
    f <- lmrob(y ~ X)
    if (is.null(mm) || f$init.S$scale < mm$init.S$scale) mm <- f
    set.seed(seed)
    g <- lmrob(y ~ X, method = "S")  # cov = ".vcov.w"
    if (is.null(s) || g$scale < s$scale) s <- g
  }
  set.seed(1)
  lt <- ltsReg(X, y)
  st <- summary(lt)  # least squares on the reweighted inliers (lts.wt): se, sigma, cov.unscaled
  out[[name]] <- list(
    lmrob_mm = list(coef = unname(coef(mm)), cov = unname(vcov(mm)), scale = mm$scale,
                    se = unname(sqrt(diag(vcov(mm)))), init_coef = unname(coef(mm$init.S)),
                    cov_method = mm$control$cov),
    lmrob_s = list(coef = unname(coef(s)), cov = unname(vcov(s)), scale = s$scale,
                   se = unname(sqrt(diag(vcov(s)))), cov_method = s$control$cov),
    ltsReg = list(coef = unname(lt$coefficients), se = unname(st$coefficients[, 2]),
                  sigma = st$sigma, cov_unscaled = unname(st$cov.unscaled),
                  weights = unname(lt$lts.wt))
  )
}
writeLines(toJSON(out, digits = NA, auto_unbox = TRUE, pretty = TRUE),
           "tests/robust/data/r_inference.json")
