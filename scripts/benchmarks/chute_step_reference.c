/* Reference C implementation of ONE thing: the explicit Euler step of the 2D A–h system
 * exactly as pde_granular/numerics/chute_kernels.py `_rows` computes it (same padded layout, same
 * upwind faces, same formula order), compiled by scripts/benchmarks/shallow_chute_step.py with
 * `gcc -O3 -march=native -ffast-math` and called through ctypes, single-threaded.
 *
 * It is not used by the package. It answers one question in the benchmark: how fast can
 * this stencil run on this CPU when an optimising C compiler (with `restrict`, i.e. no
 * aliasing checks) generates the code — the ceiling against which the numba kernel and
 * the 30x target are judged. The benchmark checks that it gives the same state as the
 * package's kernel (to round-off) before it prints its time.
 *
 * REAL is double or float (-DREAL=float): the same code in both precisions.
 * Constants kc[]: the layout of `kernel_constants` in numerics/chute_kernels.py (c0, c1, tiny,
 * 1/dx, 1/dx², 1/dy², α, ᾱ (must be 0 here), β, δ0, J_in, s, ½, 1, 2, ¾, π²/4, 8/(3π), 0).
 */
#include <math.h>
#include <stdlib.h>

#ifndef REAL
#define REAL double
#endif
typedef REAL R;

static void rows(int nx, int ny, const R *restrict PA, const R *restrict PH, R *restrict oA,
                 R *restrict oH, const R *kc, int outflow, R *restrict Fl, R *restrict Fr,
                 R *restrict q0, R *restrict qp) {
    const int W = ny + 2;
    const R c0 = kc[0], c1 = kc[1], tiny = kc[2], inv_dx = kc[3], inv_dx2 = kc[4],
            inv_dy2 = kc[5], alpha = kc[6], beta = kc[8], delta0 = kc[9], J_in = kc[10],
            source = kc[11], half = kc[12], one = kc[13], two = kc[14], tq = kc[15],
            pi2_4 = kc[16], c_quad = kc[17], zero = kc[18];
    for (int j = 0; j < ny; j++) {
        R h = PH[W + j + 1];
        q0[j] = alpha * h * h * h * PA[W + j + 1];
        Fl[j] = J_in;
    }
    for (int i = 0; i < nx; i++) {
        const R *am = PA + i * W, *a0 = PA + (i + 1) * W, *ap = PA + (i + 2) * W;
        const R *hm = PH + i * W, *h0 = PH + (i + 1) * W, *hp = PH + (i + 2) * W;
        R *OA = oA + (i + 1) * W, *OH = oH + (i + 1) * W;
        if (i < nx - 1) {
            for (int j = 0; j < ny; j++) qp[j] = alpha * hp[j + 1] * hp[j + 1] * hp[j + 1] * ap[j + 1];
            for (int j = 0; j < ny; j++) Fr[j] = (a0[j + 1] + ap[j + 1] >= zero) ? q0[j] : qp[j];
        } else if (outflow) {
            for (int j = 0; j < ny; j++) Fr[j] = a0[j + 1] > zero ? q0[j] : zero;
        } else {
            for (int j = 0; j < ny; j++) Fr[j] = zero;
        }
        for (int j = 0; j < ny; j++) {
            const int k = j + 1;
            const R a = a0[k], h = h0[k];
            const R d = delta0 - beta * (half * (hp[k] - hm[k]) * inv_dx);
            const R lap = (ap[k] - two * a + am[k]) * inv_dx2 + (a0[k + 1] - two * a + a0[k - 1]) * inv_dy2;
            const R lam = d - one - pi2_4 / (h * h);
            const R cq = c_quad * (two - d);
            const R r = lam * a + lap + cq * a * a - tq * a * a * a + source;
            const R v = c0 * a + c1 * r;
            OA[k] = fabs(v) < tiny ? zero : v;
            OH[k] = c0 * h - c1 * (Fr[j] - Fl[j]) * inv_dx;
        }
        OA[0] = OA[ny]; OA[ny + 1] = OA[1];
        OH[0] = OH[ny]; OH[ny + 1] = OH[1];
        R *t = Fl; Fl = Fr; Fr = t;
        t = q0; q0 = qp; qp = t;
    }
    /* Neumann ghost rows in x */
    for (int j = 0; j < W; j++) {
        oA[j] = oA[W + j]; oH[j] = oH[W + j];
        oA[(nx + 1) * W + j] = oA[nx * W + j]; oH[(nx + 1) * W + j] = oH[nx * W + j];
    }
}

/* `steps` Euler steps ping-ponging between the padded pairs (PA, PH) and (QA, QH), which
 * both start as the padded state; returns 0 if the result is in (PA, PH), 1 if in (QA, QH). */
int euler_steps(int nx, int ny, R *PA, R *PH, R *QA, R *QH, const R *kc, int outflow,
                int steps) {
    R *buf = malloc(4 * (size_t)ny * sizeof(R));
    for (int s = 0; s < steps; s++) {
        if (s % 2 == 0) rows(nx, ny, PA, PH, QA, QH, kc, outflow, buf, buf + ny, buf + 2 * ny, buf + 3 * ny);
        else rows(nx, ny, QA, QH, PA, PH, kc, outflow, buf, buf + ny, buf + 2 * ny, buf + 3 * ny);
    }
    free(buf);
    return steps % 2;
}
