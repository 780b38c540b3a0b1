package com.kuka.roboticsAPI.geometricModel;

/** Stub: Cartesian degrees of freedom. TRANSL and ROT as KST uses them; X, Y, Z, A, B, C
 * (A about z, B about y, C about x) [verify]. */
public enum CartDOF {
    X, Y, Z, A, B, C, TRANSL, ROT, ALL
}
