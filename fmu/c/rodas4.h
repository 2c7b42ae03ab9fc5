/* rodas4.h -- coefficients of RODAS4 (Hairer & Wanner, "Solving Ordinary Differential Equations
 * II", 2nd ed., 1996, sec. IV.7; rodas.f METH = 1, as in KPP's Rosenbrock integrator), in the form
 *   (I/(h*gamma) - J) k_i = f(z0 + sum_{j<i} a_ij k_j) + sum_{j<i} (c_ij / h) k_j,
 *   z1 = z0 + sum_j m_j k_j,   err = k_6   (a_6j = a_5j, a_65 = 1, m_j = a_6j, m_6 = 1).
 * Shared by the CS FMUs' solver (plant_solver.c) and the Model Exchange integrator (me_driver.c). */
#ifndef PNEUMO_RODAS4_H
#define PNEUMO_RODAS4_H

static const double GAMMA = 0.25;
/* a_ij, i = 2..6 (row-wise, strictly lower triangle) */
static const double A21 = 1.544;
static const double A31 = 0.9466785280815826, A32 = 0.2557011698983284;
static const double A41 = 3.314825187068521, A42 = 2.896124015972201, A43 = 0.9986419139977817;
static const double A51 = 1.221224509226641, A52 = 6.019134481288629, A53 = 12.53708332932087,
                    A54 = -0.6878860361058950;
static const double C21 = -5.6688;
static const double C31 = -2.430093356833875, C32 = -0.2063599157091915;
static const double C41 = -0.1073529058151375, C42 = -9.594562251023355, C43 = -20.47028614809616;
static const double C51 = 7.496443313967647, C52 = -10.24680431464352, C53 = -33.99990352819905,
                    C54 = 11.70890893206160;
static const double C61 = 8.083246795921522, C62 = -7.981132988064893, C63 = -31.52159432874371,
                    C64 = 16.31930543123136, C65 = -6.058818238834054;

#endif
