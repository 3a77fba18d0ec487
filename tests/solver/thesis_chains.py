"""A direct transcription of the thesis chain equations (section 3.3), matrix by matrix.

Independent of the solver on purpose: the only change from the printed text is the
misprint in D_MCP^TM (second row, third column printed as -cos(phi_TW), third row as
sin(phi_TW)); the sentences describe a rotation phi_MCP about z after a rotation phi_TW
about x, whose third column is (0, -sin, cos).
"""
from math import cos, sin

import numpy as np


def D_TR_0(phi_tr):
    return np.array([[0, 0, -1, 0],
                     [sin(phi_tr), cos(phi_tr), 0, 0],
                     [cos(phi_tr), -sin(phi_tr), 0, 0],
                     [0, 0, 0, 1]], dtype=float)


def D_TM_TR(phi_tm, L_T1):
    return np.array([[cos(phi_tm), -sin(phi_tm), 0, L_T1],
                     [0, 0, 1, 0],
                     [-sin(phi_tm), -cos(phi_tm), 0, 0],
                     [0, 0, 0, 1]], dtype=float)


def D_MCP_TM(phi_mcp, phi_tw, L_T2):
    return np.array([[cos(phi_mcp), -sin(phi_mcp), 0, L_T2],
                     [sin(phi_mcp) * cos(phi_tw), cos(phi_mcp) * cos(phi_tw), -sin(phi_tw), 0],
                     [sin(phi_mcp) * sin(phi_tw), cos(phi_mcp) * sin(phi_tw), cos(phi_tw), 0],
                     [0, 0, 0, 1]], dtype=float)


def D_DIP_MCP(phi_dip, L_T3):
    return np.array([[cos(phi_dip), -sin(phi_dip), 0, L_T3],
                     [sin(phi_dip), cos(phi_dip), 0, 0],
                     [0, 0, 1, 0],
                     [0, 0, 0, 1]], dtype=float)


def D_TIP(L):
    return np.array([[1, 0, 0, L], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def D_ABD_0(phi_abd, L_I1):
    return np.array([[cos(phi_abd), 0, sin(phi_abd), L_I1],
                     [0, 1, 0, 0],
                     [-sin(phi_abd), 0, cos(phi_abd), 0],
                     [0, 0, 0, 1]], dtype=float)


def D_Z(phi, L):
    """D_MCP^ABD (L = 0), D_PIP^MCP (L = L_I2), D_DIP^PIP (L = L_I3): rotation about z."""
    return np.array([[cos(phi), -sin(phi), 0, L],
                     [sin(phi), cos(phi), 0, 0],
                     [0, 0, 1, 0],
                     [0, 0, 0, 1]], dtype=float)


def thumb_points(phi_tr, phi_tm, phi_mcp, phi_tw, phi_dip, L_T1, L_T2, L_T3, L_T4):
    """Origins of the TM, MCP, DIP (IP) and tip frames in the thesis base frame."""
    D_TM = D_TR_0(phi_tr) @ D_TM_TR(phi_tm, L_T1)
    D_MCP = D_TM @ D_MCP_TM(phi_mcp, phi_tw, L_T2)
    D_DIP = D_MCP @ D_DIP_MCP(phi_dip, L_T3)
    D_T = D_DIP @ D_TIP(L_T4)
    return [m[:3, 3] for m in (D_TM, D_MCP, D_DIP, D_T)]


def finger_points(phi_abd, phi_mcp, phi_pip, phi_dip, L_I1, L_I2, L_I3, L_I4):
    """Origins of the MCP, PIP, DIP and tip frames in the thesis base frame."""
    D_MCP = D_ABD_0(phi_abd, L_I1) @ D_Z(phi_mcp, 0.0)
    D_PIP = D_MCP @ D_Z(phi_pip, L_I2)
    D_DIP = D_PIP @ D_Z(phi_dip, L_I3)
    D_T = D_DIP @ D_TIP(L_I4)
    return [m[:3, 3] for m in (D_MCP, D_PIP, D_DIP, D_T)]
