/* A stand-alone DAQP run of a sequence of QPs with one H and A (warm-started like the controller), for
 * bench/float32_case.py. Reads "n m ms K", H (n*n), A ((m-ms)*n, row-major), then K times f (n), bu (m),
 * bl (m); prints per QP: exitflag, iterations, x (n), lam (m). Build with -DDAQP_SINGLE_PRECISION for float. */
#include <stdio.h>
#include <stdlib.h>
#include "api.h"
#include "daqp.h"
#include "utils.h"

static double rd(void) {
    double v;
    if (scanf("%lf", &v) != 1) exit(3);
    return v;
}

int main(void) {
    int n, m, ms, K;
    if (scanf("%d %d %d %d", &n, &m, &ms, &K) != 4) return 2;
    c_float *H = malloc(sizeof(c_float) * n * n), *f = malloc(sizeof(c_float) * n);
    c_float *A = malloc(sizeof(c_float) * (m - ms) * n);
    c_float *bu = malloc(sizeof(c_float) * m), *bl = malloc(sizeof(c_float) * m);
    c_float *x = malloc(sizeof(c_float) * n), *lam = malloc(sizeof(c_float) * m);
    int *sense = calloc(m, sizeof(int));
    for (int i = 0; i < n * n; i++) H[i] = (c_float)rd();
    for (int i = 0; i < (m - ms) * n; i++) A[i] = (c_float)rd();
    DAQPProblem qp = {n, m, ms, H, f, A, bu, bl, sense, NULL, 0, 0};
    DAQPWorkspace work = {0};
    DAQPSettings settings;
    daqp_default_settings(&settings);
    work.settings = &settings;
    DAQPResult res;
    res.x = x;
    res.lam = lam;
    for (int k = 0; k < K; k++) {
        for (int i = 0; i < n; i++) f[i] = (c_float)rd();
        for (int i = 0; i < m; i++) bu[i] = (c_float)rd();
        for (int i = 0; i < m; i++) bl[i] = (c_float)rd();
        if (k == 0) {
            c_float t;
            if (setup_daqp(&qp, &work, &t) < 0) return 1;
        } else {
            daqp_update_ldp(DAQP_UPDATE_v + DAQP_UPDATE_d, &work, &qp);
        }
        daqp_solve(&res, &work);
        printf("%d %d", res.exitflag, res.iter);
        for (int i = 0; i < n; i++) printf(" %.9g", (double)x[i]);
        for (int i = 0; i < m; i++) printf(" %.9g", (double)lam[i]);
        printf("\n");
    }
    return 0;
}
