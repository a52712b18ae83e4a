/* Timing harness for benchmarks/bench_nmpc_parts.py: appended to the NMPC's translation unit
   (mjcsd/control/nmpc_model.c and nmpc_driver.c), so it can call the driver's static
   functions.  mjcsd_bench_part(args, repeats, part) returns the mean wall time [s] of one
   repetition of `part` at the solve's inputs (z0, u_init, the model and weights in `args`):
     0  evaluate with the Gauss-Newton system (what an accepted iteration costs)
     1  evaluate, the cost only (a rejected line-search step, the start, the final states)
     2  the horizon's model steps with their Jacobians, chained as in a simulation
     3  the horizon's RK4 steps with Jacobians, each from an independent state (no chain)
     4  the horizon's RK4 steps without Jacobians, chained (the simulation alone)
     5  the same, each from an independent state (no chain)
   A checksum of the results is folded into a static so no repetition can be optimised away. */
static volatile double mjcsd_bench_sink;

double mjcsd_bench_part(const MjcsdNmpcArguments *args, int repeats, int part)
{
    Problem pb;
    const int np = args->np, nc = args->nc, substeps = args->substeps;
    const double h = args->dt / substeps;
    double *hess = malloc(sizeof(double) * ((size_t)nc * nc + nc + (size_t)np * (NX * NX + 3 * NX) + NX
                                            + (size_t)nc * nc * NX));
    double *grad = hess + (size_t)nc * nc, z[NX], zn[NX], a[NX * NX], b[NX];
    double checksum = 0.0, started;
    int r, k;
    if (!hess) return -1.0;
    memset(&pb, 0, sizeof pb);
    pb.np = np; pb.nc = nc; pb.substeps = substeps; pb.dt = args->dt;
    pb.first_move_penalised = args->first_move_penalised;
    cartpole_model(args->params, &pb.model); pb.q = args->q; pb.p = args->p; pb.r = args->r; pb.s = args->s;
    pb.z0 = args->z0; pb.u_prev = args->u_prev; pb.ref = args->ref;
    pb.a_all = grad + nc; pb.b_all = pb.a_all + (size_t)np * NX * NX; pb.we_all = pb.b_all + (size_t)np * NX;
    pb.held_all = pb.we_all + (size_t)np * NX; pb.early_all = pb.held_all + (size_t)(np + 1) * NX;
    started = monotonic_seconds();
    for (r = 0; r < repeats; ++r) {
        if (part == 0 || part == 1) {
            checksum += evaluate(&pb, args->u_init, 0, 0, part == 0 ? hess : 0, part == 0 ? grad : 0, 0);
        } else if (part == 2) {
            memcpy(z, args->z0, sizeof z);
            for (k = 0; k < np; ++k) {
                model_step(&pb, z, args->u_init[k < nc ? k : nc - 1], zn, a, b);
                memcpy(z, zn, sizeof z);
            }
            checksum += z[0] + a[0];
        } else {
            const int chained = part == 4;
            const int jacobians = part == 3;
            memcpy(z, args->z0, sizeof z);
            for (k = 0; k < np * substeps; ++k) {
                double start[NX];
                Row4 d[NX] = {{0.0, 0.0, 0.0, 0.0}, {1.0, 0.0, 0.0, 0.0}, {0.0, 1.0, 0.0, 0.0}, {0.0, 0.0, 1.0, 0.0}};
                const double u = args->u_init[0];
                memcpy(start, chained ? z : args->z0, sizeof start);
                if (!chained) start[0] += 1e-6 * k;
                if (jacobians) {
                    rk4_step(&pb.model, start, u, h, d);
                    checksum += d[1][1];
                } else {
                    rk4_step(&pb.model, start, u, h, 0);
                }
                memcpy(zn, start, sizeof zn);
                if (chained) memcpy(z, zn, sizeof z); else checksum += zn[1];
            }
            checksum += z[1];
        }
    }
    mjcsd_bench_sink = checksum;
    free(hess);
    return (monotonic_seconds() - started) / repeats;
}
